"""What a run is: the schema of a run's configuration, the experiment files that produce them, the scenes.

- ``schema``: :class:`RunConfig` and its sections (pydantic models, strict);
- ``messages``: validation errors translated into file / key / expected messages;
- ``scenes``: the paper's scenes as configuration defaults, VEGF profiles, seeded draws;
- ``experiment``: TOML experiment files, validated into a planned sweep.
"""
