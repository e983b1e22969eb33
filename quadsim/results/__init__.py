"""Results: a run's folder, reading result tables, figures and the HTML report."""
