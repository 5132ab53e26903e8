"""The sweep service (``pistonnes serve``): an HTTP API, a web page and a queue of
persistent jobs over one folder of state (README, "The sweep service").

Modules: ``app`` (the FastAPI app and uvicorn), ``routes`` (every route, one table),
``jobs`` (submissions and the worker that runs the queue), ``store`` (SQLite), ``tokens``,
``results`` (what is sent of a job's results), ``loopback`` (which clients and listening
addresses are this machine's) and ``client`` (standard library only);
``web/`` is the page. Only ``app`` and ``routes`` need the ``service`` extra (FastAPI,
uvicorn). Its commands (serve, token, submit, jobs, fetch) are pistonnes.cli.service. May import: every layer
up to pistonnes.plots, never the command line (docs/architecture.md).
"""
