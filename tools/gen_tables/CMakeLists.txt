# table generator
