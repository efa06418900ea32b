"""Ground side: the ground-station CLI, in-process scenario runner, metrics and plots."""
