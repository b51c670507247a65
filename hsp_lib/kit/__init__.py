"""The kit's own machinery (no paper content).

- ``notebooks`` the headless notebook runner (``python -m hsp_lib.kit.notebooks``): profiles, parameter
                checks, papermill runs, ``results/manifest.json``, the paper-vs-kit report
- ``checks``    checks of notebook profiles and parameter values: strict YAML, one error naming the file
                (or ``-p``), the field and the problem
- ``record``    what a notebook records: :class:`Recorder` (figures, tables, ``metrics.json``) and where
                its results folder is
- ``stats``     statistics over seeds: summaries, (stratified) bootstrap intervals, differences,
                probability of improvement, curve distances
- ``jsonio``    JSON files the kit writes and reads back, with one clear error naming a missing or broken file
- ``style``     one colour and one printed name per algorithm, the same in every figure
"""
