"""Looking at data and results: view grids, videos (t-SNE and permutation grids come with the models)."""
