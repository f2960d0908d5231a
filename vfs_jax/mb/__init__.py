"""Model-based planning over skills (paper §6): one-step models x' = f(x, o) (`model`), sampling planners
over skill sequences (`planners`: random shooting, CEM, MPPI) and the MPC episode loop (`mpc`)."""
