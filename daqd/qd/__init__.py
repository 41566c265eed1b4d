"""Quality-diversity machinery: archive, variation, discovery loops and metrics."""
