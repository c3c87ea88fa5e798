"""The ``skilladapt`` commands that need nothing but the core (the CLI itself is :mod:`skilladapt.cli`).

* :mod:`skilladapt.commands.rig`    the rig contract of collect / train / align / calibrate (``--rig MODULE:FACTORY``)
* :mod:`skilladapt.commands.learn`  ``skilladapt collect | train | align | calibrate``
* :mod:`skilladapt.commands.models` ``skilladapt models list | show | export``

The reference of every command, with an example each: docs/cli.md.
"""
