"""The ``armctl`` command line. Only typer is imported at start-up; each command imports what it
needs (numpy, the SDKs, matplotlib) inside its body."""
