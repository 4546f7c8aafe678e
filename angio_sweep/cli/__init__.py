"""The ``angio-sweep`` command, thin over the packages: ``main`` (the subcommands), ``study`` (study and suggest)."""
