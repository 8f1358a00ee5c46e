"""The service under faults: the fault matrix (`auvftc faults`), the chaos soak (`auvftc chaos`) and
what a scheduled sensor fault does to the true vehicle (`auvftc fault-effect`)."""
