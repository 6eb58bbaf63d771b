"""LearnSEES on finite grid tasks (5.1, Algorithm 1): GP cost model over cells, exploration set,
tabular finite-horizon Q-learning, and the tools that judge it (optimal safe values, figures)."""
