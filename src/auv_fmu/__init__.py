"""The FMU kit: the AUV model's FMI face, for pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0).

:mod:`auv_fmu.variables` declares variables as data (:class:`~auv_fmu.variables.Var`);
:mod:`auv_fmu.slave` is the base of every wrapper in ``fmus/``, on the face
:mod:`auv_fmu.target` names (:mod:`auv_fmu.fmi2` or :mod:`auv_fmu.fmi3`);
:mod:`auv_fmu.plant` is the base of the plant FMUs and their shared variables;
:mod:`auv_fmu.velocity`, :mod:`auv_fmu.smc` and :mod:`auv_fmu.allocation` the controller's
blocks as parts, which :mod:`auv_fmu.parts` runs alone or as one chain;
:mod:`auv_fmu.roles` the role contracts. Above the math (:mod:`auv`), below nothing: it
never imports the engine (:mod:`cosim`). ``build.py`` bundles into each FMU the modules of
this package and of :mod:`auv` its wrapper imports.
"""
