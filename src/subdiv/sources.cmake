# Sources of the subdiv module (part of the loopbound library).
