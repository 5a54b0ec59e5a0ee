"""The application layer: the only place that loads setups, opens runs, raises ``UserError``,
builds result objects (and their JSON) and writes figures.

Everything below it is pure: ``fpse_lab.analysis`` and ``fpse_lab.model`` take arrays,
dataclasses and ``EngineParams`` and return dataclasses; ``fpse_lab.runs`` reads and writes
files; ``fpse_lab.acquire`` drives instruments. The command line (``fpse_lab.cli``) only
parses arguments, calls this layer and prints what it returns.

Result objects are frozen dataclasses with attributes (not nested dicts) and a
``to_dict()`` that is exactly what ``--json`` prints (``fpse_lab.jsonio`` serialises it).
One module per concern; the public names are re-exported by ``fpse_lab`` itself.
"""
