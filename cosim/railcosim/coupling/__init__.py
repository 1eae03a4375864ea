"""The co-simulation algorithms, one interface (:class:`.master.Master`: initialize, step, run with a
recorder): Jacobi, Gauss-Seidel and iterative coupling (:mod:`.master`) and the pipelined
Gauss-Seidel with the rail's interface model (:mod:`.pipelined`)."""
