"""Plotting layer: pictures of simulation results, between the experiments (and the CLI)
above and control/simulate/model below; nothing in the library imports it.

Modules::

    trajectory  dense re-integration of a rollout for plots, NaN breaks at impacts
    portrait    phase portrait of a closed-loop run against the nominal cycle
    animate     GIF of the walking wheel (also over per-step terrain)
    bifurcation the diagram of a continued branch (θ̇* and max |μ| against λ)
    metastability  the quasi-stationary distribution of a rough-terrain run, MFPT against σ
    full_roa    the full model's empirical 3-D ROA under PFL: 2-D slices
    roa         Fig. 4: certified / sampled-sound / empirical regions of attraction, the DT recovered/failed map
"""

from rimless_jax.plotting.animate import animate_walk, world_frames
from rimless_jax.plotting.bifurcation import bifurcation_figure, save_bifurcation_diagram
from rimless_jax.plotting.full_roa import full_roa_figure, save_full_roa_figure
from rimless_jax.plotting.metastability import mfpt_sweep_figure, save_qsd_plot
from rimless_jax.plotting.portrait import save_phase_portrait
from rimless_jax.plotting.roa import StepsMap, roa_figure
from rimless_jax.plotting.trajectory import dense_trajectory, phase_breaks

__all__ = ["StepsMap", "animate_walk", "dense_trajectory", "full_roa_figure", "mfpt_sweep_figure", "phase_breaks", "roa_figure",
           "bifurcation_figure", "save_bifurcation_diagram", "save_full_roa_figure", "save_phase_portrait", "save_qsd_plot", "world_frames"]
