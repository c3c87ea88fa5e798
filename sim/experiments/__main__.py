"""``python -m skilladapt.sim.experiments accuracy|peg|tasks [options]``."""

from skilladapt.sim.experiments.cli import main

raise SystemExit(main())
