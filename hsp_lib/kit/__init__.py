"""The kit's own machinery (no paper content): the headless notebook runner (``python -m
hsp_lib.kit.notebooks``) and what a notebook records into ``results/``."""
