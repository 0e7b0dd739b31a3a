"""One control cycle and what it needs: the loop, the supervisor, command limits, pacers,
references and set points, the lifecycle table and the run's metrics. Imports no daemon."""
