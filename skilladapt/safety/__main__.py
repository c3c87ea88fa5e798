"""``python -m skilladapt.safety``: the fuzz benchmark of every route (:mod:`skilladapt.safety.fuzz`)."""

from skilladapt.safety.fuzz import main

raise SystemExit(main())
