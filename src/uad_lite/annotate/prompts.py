"""The VLM prompts: the paper's system and user prompts (UAD, appendix), verbatim, as default templates.

``{CLUSTER_COLORS}`` and ``{OBJ_CATEGORY}`` are filled by :func:`user_prompt`.
"""

from __future__ import annotations

SYSTEM_PROMPT = """\
Given (a) the category of an object, (b) a reference image of the original image, (c) an image visualizing clustering of the object into a few regions, each indicated by a distinct color, and (d) a related list of used colors, please:
1. Identify specific regions of the object that serve different purposes in various manipulation tasks. 
- Focus on crucial parts and offer detailed and fine-grained descriptions of the regions of interest.
- For each identified region, provide both a Region Description and a Region for action xxx. For example, "handle of plastic bag -- region for agent to hold and lift the bag." Use double quotes only to represent a string element. 
- Avoid using multiple single quotes for an element. For example, instead of "adjusting the lamp's position", use "adjusting the lamp's position." Avoid trivial regions like: power cord, power plug, seal, small edges, small corners, different sides of the walls or body, interior base, or exterior edge.
2. Match the colored region in (c) with the proposed task in step 1, considering the functionality and the granularity of the task. The requirements are as follows:
- Compare the original image to the proposals to find the colored region that matches the description, considering the context provided by the explanation. For example, if a given proposal image indicates that the red region covers the handle, and the description mentions a task related to the handle, you should identify the answer as "Red."
- When the described region is clustered into more than one cluster on the image, pick the cluster that is most appropriate according to the explanation provided in the description.
- If the described region is within a cluster but still contains other parts of the object, you should still select the cluster.
- Consider the reason/explanation to make the final decision, and provide your best guess.
If you cannot identify the counterpart on the given image, give your best guess. Do not say you cannot identify something."""

USER_PROMPT = """\
The first image is the original image of the object, and the second image shows the clustering of regions in colors.
This is the color list: {CLUSTER_COLORS}, and this is the object category:{OBJ_CATEGORY}.
I need you to propose the task-guided fine-grained region description and match region description with the one most appropriate color in the images.
Output format: Start with the word "ANSWER: ", followed by a dict, where each key-value pair is in the format of "region description -- region for xxx" : "Color", separated by commas. Specifically, the content after "ANSWER: " should be parseable with Python's ast.literal_eval() and nothing else. All elements in the dict keys or values should be enclosed by double quotes only. The color could only be one color, with the first letter of the color name capitalized and the rest in lowercase."""

REASK_PROMPT = """\
Your answer could not be used: {REASON}
Answer again in the required format: the word "ANSWER: " followed by a dict that Python's ast.literal_eval() parses, mapping "region description -- region for xxx" to exactly one color from this list: {CLUSTER_COLORS}."""


def user_prompt(colours: list[str], category: str, template: str = USER_PROMPT) -> str:
    return template.replace("{CLUSTER_COLORS}", str(list(colours))).replace("{OBJ_CATEGORY}", category)


def reask_prompt(reason: str, colours: list[str], template: str = REASK_PROMPT) -> str:
    return template.replace("{REASON}", reason).replace("{CLUSTER_COLORS}", str(list(colours)))
