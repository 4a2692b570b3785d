"""The interactive explorer (``designrl explore``): move a terrain slider, see the selected
designs change and watch the top one drive.

How the pieces fit:

- ``controls``: slider positions (height, density, seed) checked and turned into a course.
- ``session``: the model behind the page: the loaded network, the current terrain, and one
  selection per slider change (terrain, ranked designs, height-map image) in milliseconds.
- ``views``: what the page receives, each JSON answer as a frozen record with ``to_json()``.
- ``live``: the live view. A worker process owns a headless PyBullet simulator, drives the
  chosen design and sends rendered frames back; a newer job cancels the one it replaces
  between two control steps.
- ``messages``: what the worker sends the app, one frozen record per kind of event.
- ``app``: the Starlette web app (JSON API, a server-sent event stream of frames, the
  static page in ``static/``) served by uvicorn on 127.0.0.1.
- ``desktop``: ``gui=pybullet``, the same sliders as PyBullet debug parameters in its window.
- ``process``: ``designrl explore`` started as a child process (the benchmark and tests);
  ``designrl.apps.bench.browser`` drives its page in Chromium.
"""
