"""Protocols: what drives a ``Simulation`` through the phases of an experiment.

A scene module (``dem_core.scenes``) describes and validates an experiment; a protocol runs it:

``shear_test``     the direct shear test's phases on a ``scenes.shear_box.ShearBox`` —
                   deposition, consolidation under the servo-controlled cap, the switch to the
                   shear phase's tangential model, shearing — and the box's gauges (the wall
                   forces, Formula 5, the cap load, the escape count)
``shear_run``      one whole run into a dataset: the phases in order, the checkpoint of the
                   consolidated sample and the restart from one, the run's status and summary
``shear_resume``   a run stopped while shearing carried on from its last shear frame: the
                   shear checkpoint each frame stores, its checks against the scene, the
                   reopened dataset and the exact restore
``shear_summary``  the numbers a finished shear run is judged by (peak and residual stress
                   ratio, dilation, servo and Formula 5 accuracy, the shear-phase closure) and
                   the plain-language warnings when they cannot be trusted
"""
