"""The FMU kit: the AUV model's FMI 2.0 face, for pythonfmu.

:mod:`auv_fmu.slave` declares variables as data (:class:`~auv_fmu.slave.Var`) and is the
base of every wrapper in ``fmus/``; :mod:`auv_fmu.plant` is the base of the plant FMUs and
their shared variables; :mod:`auv_fmu.roles` the role contracts. Above the math
(:mod:`auv`), below nothing: it never imports the engine (:mod:`cosim`). ``build.py``
bundles into each FMU the modules of this package and of :mod:`auv` its wrapper imports.
"""
