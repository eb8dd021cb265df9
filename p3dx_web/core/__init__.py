"""Small shared vocabulary every layer may import: types, events, settings, schemas, logging."""
