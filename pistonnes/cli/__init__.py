"""The ``pistonnes`` command line: its parser and commands (``main``, whose ``main`` is
the console script), the robust-design commands (``robust``), the service's commands
(``service``), what every command checks first (``options``), the executor's flags that
sweep and serve share (``executor_flags``), the words of a sweep's summary
(``sweep_text``), the terminal progress line (``progress``) and how signals stop a sweep
(``interrupts``). The top layer: may import everything (docs/architecture.md)."""
