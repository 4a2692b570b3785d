"""The explorer's change notifier is woken from a signal handler: the stop signal's handler
runs on the event loop's thread, between two bytecodes of a stream that may be holding the
notifier's lock at that moment."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import textwrap

from designrl.apps.explorer.live import ChangeNotifier

# In a child process, so a deadlock fails the test by its timeout instead of hanging pytest.
_SIGNAL_WHILE_HELD = textwrap.dedent(
    """
    import signal
    from designrl.apps.explorer.live import ChangeNotifier

    notifier = ChangeNotifier()
    woken = []
    signal.signal(signal.SIGUSR1, lambda signum, frame: (notifier.notify(), woken.append(1)))
    with notifier._lock:  # what a stream holds while it registers or drops its waiter
        signal.raise_signal(signal.SIGUSR1)
    assert woken == [1], woken
    print("notified")
    """
)


def test_a_signal_handler_can_notify_while_its_thread_holds_the_lock() -> None:
    done = subprocess.run(
        [sys.executable, "-c", _SIGNAL_WHILE_HELD], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "notified"


def test_a_notify_wakes_a_waiter_before_its_timeout() -> None:
    async def scenario() -> float:
        notifier = ChangeNotifier()
        loop = asyncio.get_running_loop()
        changed = False

        def change() -> None:
            nonlocal changed
            changed = True
            notifier.notify()

        loop.call_later(0.05, change)
        started = loop.time()
        await notifier.wait(lambda: changed, timeout=30)
        return loop.time() - started

    assert asyncio.run(scenario()) < 5
