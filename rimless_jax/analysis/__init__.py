"""Analysis layer: regions of attraction (paper §3.4, §4.3; thesis §2.3.3, §4.2.4).

Modules::

    batch      sharded (jax.sharding Mesh + shard_map), chunked batch evaluation
    empirical  empirical ROA: sample grids, batched bisection of the boundary, 2-D maps
    sos_roa    SOS ROA programs (DT and CT) and the exact univariate level-set check
"""
