"""Results of a flight: tracking metrics, plots (the only matplotlib importer) and run folders."""
