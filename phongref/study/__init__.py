"""The trade between speed and accuracy, measured against exact surfaces.

:mod:`~phongref.study.metrics` (errors against the exact image),
:mod:`~phongref.study.sweep` (configurations measured side by side; ``phongref tradeoff``),
:mod:`~phongref.study.plan` (the fastest configuration within an error bound; ``phongref plan``),
:mod:`~phongref.study.plot` (error against frame time, the Pareto front),
:mod:`~phongref.study.commands` (the two commands' options and output).
It sits on top, beside the API and the command line, whose renderers it times.
"""
