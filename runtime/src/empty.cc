// Placeholder translation unit for a module whose directory has no sources yet.
