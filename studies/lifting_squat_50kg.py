"""Canonical task of issue 8: 50 kg bag, squat lift, load close.

Load model and FE segment (spinefem.study.lifting): writes results/lifting/squat_50kg/
(summary.json,
CSVs, posture.png, sectors.png). Run: mpirun -n 2 .venv/bin/python studies/lifting_squat_50kg.py
[--config FILE] [--out DIR] [--no-fe] [--force].
"""

from spinefem.study.lifting import study_main

if __name__ == "__main__":
    study_main("squat_50kg")
