"""The click commands, one module each (``group.COMMANDS`` lists them), with what only they use:
the shared options (``options``), the tables and JSON of ``evaluate`` (``report``), the console
(``console``) and the generator of ``docs/cli.md`` (``clidoc``)."""
