"""What each ``focusnav`` verb does, as typed functions (the CLI only parses and
dispatches): ``train``, ``play``, ``demo``, ``export``, ``view_sensors``.

Imports point one way: workflows use tasks, learning, evaluation, models and deploy;
nothing below imports a workflow.
"""
