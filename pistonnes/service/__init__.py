"""The sweep service (``pistonnes serve``): an HTTP API, a web page and a queue of
persistent jobs over one folder of state (README, "The sweep service").

Modules: ``app`` (the FastAPI app and uvicorn), ``routes`` (every route, one table),
``jobs`` (submissions and the worker that runs the queue), ``store`` (SQLite), ``tokens``,
``results`` (what is sent of a job's results), ``client`` (standard library only) and
``cli`` (the serve, token, submit, jobs and fetch commands); ``web/`` is the page.
Only ``app`` and ``routes`` need the ``service`` extra (FastAPI, uvicorn).
"""
