"""The math of Zhu, Hua and Sun (2014): plant, neurons, backstepping, adaptive SMC, allocation.

Plain floats and numpy; no FMI, no pythonfmu, no pandas (checked by import-linter).
Modules: :mod:`auv.plant`, :mod:`auv.allocation`, :mod:`auv.neuron`, :mod:`auv.kinematic`,
:mod:`auv.smc`, :mod:`auv.reference`, :mod:`auv.variants`, :mod:`auv.components` (the
stateful blocks), :mod:`auv.composition` (them wired in-process) and :mod:`auv.parameters`
(defaults). The FMUs' face is :mod:`auv_fmu`, the paper's study :mod:`auv_study`.
"""
