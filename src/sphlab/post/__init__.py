"""Post-processing on top of run folders: figures (:mod:`.plotting`), the animation
(:mod:`.animation`), the report (:mod:`.report`), the acceptance checks (:mod:`.acceptance`), how
each case is shown (:mod:`.presentation`) and the outputs a run makes beside the solver and at its
end (:mod:`.outputs`). Nothing below this package imports it."""
