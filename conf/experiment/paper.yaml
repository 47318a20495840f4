# @package _global_
# Thesis Table 7.1 at full scale (100e6 frames, curriculum 30e6 to 80e6): the group files'
# defaults are the thesis's, so this experiment changes nothing but its name. An experiment
# sets only what it changes; a value repeated here would hide every group option's own value.
experiment: paper
