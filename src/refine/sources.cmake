# Sources of the refine module (part of the loopbound library).
