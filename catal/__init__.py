"""CATAL: causally disentangled task representations (HSIC independence, soft intervention indicator,
consistency, remapped reconstruction, the z_s / z_l / z_g split). The method lands with issue 4."""
