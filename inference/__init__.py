"""What is derived from the models: belief filter, estimators, divergences, rules, diagnostics."""
