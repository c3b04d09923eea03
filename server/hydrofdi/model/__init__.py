"""Physics core: parameters, the valve-cylinder plant, faults, simulation."""
