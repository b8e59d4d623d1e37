"""The math of Zhu, Hua and Sun (2014): plant, neurons, backstepping, adaptive SMC, allocation.

Pure numpy, no FMI. Modules: :mod:`auv.plant`, :mod:`auv.allocation`, :mod:`auv.neuron`,
:mod:`auv.kinematic`, :mod:`auv.smc`, :mod:`auv.reference`, :mod:`auv.components`
(the stateful blocks) and :mod:`auv.parameters` (defaults). :mod:`auv.fmi` is the FMU base.
"""
