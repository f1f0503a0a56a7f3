"""``synform report``: figures like the paper's Figs. 9-18 and an index.html from a run folder."""
