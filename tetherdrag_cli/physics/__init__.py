"""One state's drag and nothing else: environment, element model, split rules, reference."""
