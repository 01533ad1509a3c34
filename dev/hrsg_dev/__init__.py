"""hrsg_dev: studies and benchmarks of the workspace, outside the product packages.

Not installed with the ROS packages: ``env.sh`` puts ``dev/`` on ``PYTHONPATH``. ``hrsg bench``
loads the bench sections from here when present
(:data:`hrsg_bringup.commands.bench.SECTION_MODULES`); the studies run as
``python -m hrsg_dev.<study>`` and write under docs/results.
"""
