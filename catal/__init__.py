"""CATAL: causally disentangled task representations.

Modules by responsibility: `catal.hsic` (independence, Eq. 2-3), `catal.intervention` (soft intervention
indicator, Eq. 5-6, and the guard against its degenerate optimum), `catal.losses` (consistency and remapping,
Eq. 7-8), `catal.decoder` (reconstruction, Eq. 9), `catal.method` (`CATALConfig` with the ablation switches,
the z_s / z_l / z_g split, representation filtering, and the `CATAL` task encoder).
"""
