"""The four baselines, one module each: Offline PEARL, FOCAL, CORRO, CSRO. They land with issue 4."""
