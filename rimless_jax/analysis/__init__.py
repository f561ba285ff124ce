"""Analysis layer: regions of attraction (paper §3.4, §4.3; thesis §2.3.3, §4.2.4).

Modules, one concept each::

    level_set       the largest SOS level set of V = p y² on one section: one SDP, checked
                    against the exact real roots of dV (LevelSet, roa_level, exact_level)
    taylor          Taylor coefficients of scalar JAX functions (jet; nested-grad fallback)
    dt_certificate  SOS ROA estimate (not certified) of the DT loop on θ = 0 (dt_roa, dt_exact_map, DTEstimate)
    ct_certificate  SOS ROA slices (not certified) of the CT loop per section (ct_roa, CTFamily, OpenLoopCT)
    ct_tube         one level over all CT sections with the impact and clip checked (ct_tube)
    validated       the certified DT region of attraction: ball arithmetic (python-flint) on the
                    true closed-loop map (certify_dt, prove_interval)
    validated_full  a proven ellipsoid in the full model's 3-D region under PFL + DT: second-order
                    jets in ball arithmetic over the θ-domain flow (certify_full, arb_full_map)
    batch           sharded (jax.sharding Mesh + shard_map), chunked batch evaluation
    empirical       empirical ROA: sample grids, batched bisection of the boundary, 2-D maps
    study           the ROA study behind ``rimless-jax roa`` and Fig. 4
    markov          absorbing Markov chains: mean absorption time, Perron root, quasi-stationary law
    metastability   rough terrain: mean first passage time to a fall (Markov chain, Monte Carlo)

The SOS modules import cvxpy; import them directly (nothing is imported here, so the empirical
and batch modules load without it). Their statuses are ``rimless_jax.status.LevelStatus``.
"""
