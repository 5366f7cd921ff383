# Sources of the bounds module (part of the loopbound library).
