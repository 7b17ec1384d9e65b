"""Ground truth from LIGGGHTS: configs, decks, the runner and dataset assembly."""
