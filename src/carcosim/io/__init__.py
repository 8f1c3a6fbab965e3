"""Files in and out: hostile archives read with limits (:mod:`~carcosim.io.archives`), results and JSON
(:mod:`~carcosim.io.results`), and atomic writes (:mod:`~carcosim.io.atomic`)."""
