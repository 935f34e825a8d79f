# A nested type that itself nests one (transitive references, sorted by name).
Empty empty
uint64[] values
