"""The ``armctl`` command line. ``armctl --help`` imports typer, the app and the listing of the
commands (``armctl.cli.listing``), and no command module (``armctl.cli.lazy``); a command's module
is imported when it runs. Numpy, the SDKs and matplotlib are imported inside the body that needs
them (each such module says why in its ``# lazy imports:`` line); everything else at the top."""
